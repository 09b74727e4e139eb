"""Detaching values from the tape.

Sampling is detached (docs/estimator.md §3.1): sampled directions, distances and pdfs are
computed from values that carry no gradient, so that weights are f(π) / p with p constant.
Warp has no stop-gradient builtin; these identity functions with an empty adjoint are one.
"""
import warp as wp


@wp.func
def detach_f(x: float):
    return x


@wp.func_grad(detach_f)
def _adj_detach_f(x: float, adj_ret: float):
    pass


@wp.func
def detach_v(x: wp.vec3):
    return x


@wp.func_grad(detach_v)
def _adj_detach_v(x: wp.vec3, adj_ret: wp.vec3):
    pass
