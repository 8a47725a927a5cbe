"""The numba shim: switched off by its environment variable, the same function either way."""

from __future__ import annotations

from mecanum_ros_common.jit import jit_or_python


def _twice(x):
    return 2 * x


def test_the_disable_variable_gives_the_python_fallback(monkeypatch):
    monkeypatch.setenv('MECANUM_TEST_NO_NUMBA', '1')
    njit, accelerated = jit_or_python('MECANUM_TEST_NO_NUMBA')
    assert not accelerated
    assert njit(_twice) is _twice  # @njit
    assert njit(cache=True)(_twice) is _twice  # @njit(...)


def test_compiled_or_not_the_function_computes_the_same(monkeypatch):
    monkeypatch.delenv('MECANUM_TEST_NO_NUMBA', raising=False)
    njit, _ = jit_or_python('MECANUM_TEST_NO_NUMBA')
    assert njit(cache=False)(_twice)(21) == 42
