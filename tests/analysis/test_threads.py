"""BLAS threads are limited inside identification, and the caller's setting comes back."""

from threadpoolctl import threadpool_info

from fpse_lab.analysis.threads import small_blas


def blas_threads() -> list[int]:
    return [pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"]


def test_small_blas_limits_and_restores():
    before = blas_threads()
    with small_blas():
        assert all(n == 1 for n in blas_threads())
    assert blas_threads() == before
