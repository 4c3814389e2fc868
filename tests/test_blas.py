"""dynmtf.blas: the fits run BLAS on one thread and give the user's setting back."""

import importlib
import threading

import numpy as np
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from dynmtf.blas import single_threaded


def _blas_threads() -> set[int]:
    return {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}


@pytest.fixture
def two_threads():
    """BLAS at 2 threads for the test (a 1-core runner would make the checks vacuous)."""
    if not _blas_threads():
        pytest.skip("no BLAS that threadpoolctl can see")
    with threadpool_limits(2, user_api="blas"):
        assert _blas_threads() == {2}
        yield


def test_the_limit_is_one_thread_and_is_undone(two_threads):
    with single_threaded():
        assert _blas_threads() == {1}
        with single_threaded():
            assert _blas_threads() == {1}
        assert _blas_threads() == {1}  # the outer block still holds it
    assert _blas_threads() == {2}


def test_a_worker_thread_leaves_the_pool_alone(two_threads):
    """OpenBLAS's pthreads pool is one per process and threadpoolctl lets one thread set it:
    a fit in a worker thread neither limits nor unsettles it."""
    seen = []

    def worker():
        for _ in range(20):
            with single_threaded():
                seen.append(_blas_threads())

    threads = [threading.Thread(target=worker) for _ in range(3)]
    for t in threads:
        t.start()
    with single_threaded():  # the main thread's limit, while the workers run
        main_inside = _blas_threads()
    for t in threads:
        t.join()
    assert main_inside == {1}
    assert len(seen) == 60  # the workers ran their fits
    assert _blas_threads() == {2}


def test_an_exception_inside_still_restores(two_threads):
    with pytest.raises(ZeroDivisionError), single_threaded():
        raise ZeroDivisionError
    assert _blas_threads() == {2}


def test_the_environment_can_turn_it_off(two_threads, monkeypatch):
    monkeypatch.setenv("DYNMTF_BLAS_THREADS", "all")
    with single_threaded():
        assert _blas_threads() == {2}


def test_the_wiener_prior_is_fitted_on_one_blas_thread(two_threads, monkeypatch):
    wiener_mod = importlib.import_module("dynmtf.restore.wiener")
    seen = []
    real = wiener_mod._fisher_scoring

    def recording(*args, **kwargs):
        seen.append(_blas_threads())
        return real(*args, **kwargs)

    monkeypatch.setattr(wiener_mod, "_fisher_scoring", recording)
    g = np.random.default_rng(0).random((64, 64))
    fit = wiener_mod.fit_prior(np.fft.rfft2(g), np.ones((64, 33)), (64, 64))
    assert fit["sigma"] > 0 and seen == [{1}]
    assert _blas_threads() == {2}


@pytest.mark.parametrize(
    "module,public,private,args",
    [
        ("dynmtf.mtf.estimate", "estimate_motion", "_estimate_motion", (np.zeros((64, 64)),)),
        ("dynmtf.mtf.fit", "fit_motion", "_fit_motion", ([],)),
        ("dynmtf.mtf.edge", "measure_edge", "_measure_edge", (np.zeros((64, 64)),)),
    ],
)
def test_the_model_fits_run_on_one_blas_thread(
    two_threads, monkeypatch, module, public, private, args
):
    mod = importlib.import_module(module)
    seen = []

    def body(*a, **k):
        seen.append(_blas_threads())
        return "done"

    monkeypatch.setattr(mod, private, body)
    assert getattr(mod, public)(*args) == "done"
    assert seen == [{1}]
    assert _blas_threads() == {2}
