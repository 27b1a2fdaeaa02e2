"""The executor seam: every backend returns the same results for the same items."""
import numpy as np
import pytest

from quadlink.studies.montecarlo import Scenario, merge, run_chunk
from quadlink.studies.executor import DaskExecutor, ExecutorError, LocalExecutor, SerialExecutor, make_executor
from quadlink.core.params import load_airframe, load_gains

SC = Scenario(load_airframe(), load_gains(), vary=(("mass", 0.3), ("inertia", 0.3)), wind_mean_m_s=2.0,
              wind_gust_m_s=1.0, duration_s=1.0, seed=7, hold_s=0.0)
ITEMS = [(SC, 0, 3), (SC, 3, 4), (SC, 4, 8)]


@pytest.fixture(scope="module")
def serial():
    with SerialExecutor() as ex:
        return merge([r for _, r in ex.imap_unordered(run_chunk, ITEMS)])


def _same(a, b):
    keys = [k for k in a if not k.startswith("_")]
    assert keys == [k for k in b if not k.startswith("_")]
    for k in keys:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.mark.parametrize("spec,error", [
    ("bogus", "bogus"), ("local:0", "local:0"), ("local:x", "local:x"),
    ("dask://nohost", "dask://nohost"), ("dask://h:99999", "dask://h:99999"), ("dask://:8786", "dask://:8786")])
def test_bad_specs_are_one_line_errors_naming_the_value(spec, error):
    with pytest.raises(ExecutorError) as e:
        make_executor(spec)
    assert error in str(e.value) and "\n" not in str(e.value)


def test_spec_parsing():
    assert isinstance(make_executor("serial"), SerialExecutor)
    assert make_executor("local:3").workers == 3
    assert make_executor("local").workers >= 1


def test_local_processes_give_the_serial_results(serial):
    with LocalExecutor(2) as ex:
        got = dict(ex.imap_unordered(run_chunk, ITEMS))
    assert sorted(got) == [0, 1, 2]                          # every item, with its index
    _same(merge(list(got.values())), serial)


def test_dask_localcluster_gives_the_serial_results(serial):
    distributed = pytest.importorskip("distributed", reason="dask[distributed] not installed (extra quadlink[cluster])")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, protocol="tcp://",
                                  dashboard_address=":0") as cluster:   # a free port: parallel runs
        host_port = cluster.scheduler_address.replace("tcp://", "")
        with make_executor(f"dask://{host_port}") as ex:      # the --executor dask://HOST:PORT path
            assert isinstance(ex, DaskExecutor) and ex.workers == 2
            got = dict(ex.imap_unordered(run_chunk, ITEMS))
    assert sorted(got) == [0, 1, 2]
    _same(merge(list(got.values())), serial)


def test_unreachable_scheduler_is_a_one_line_error():
    pytest.importorskip("distributed", reason="dask[distributed] not installed (extra quadlink[cluster])")
    with pytest.raises(ExecutorError, match="127.0.0.1:9"):
        DaskExecutor("127.0.0.1:9", timeout_s=1.0)
