"""Sweeps on Dask distributed: the same rows as the local path, streamed and resumable.

A ``LocalCluster`` of two worker processes on loopback (one thread each, no dashboard) stands
for a real cluster; the sweep talks to it through its scheduler address, as ``ccrl sweep
--scheduler tcp://HOST:8786`` does. Every socket of these clusters is bound to 127.0.0.1.
"""
from __future__ import annotations

import os
from typing import Iterator

import pytest
import yaml

from ccrl_ros.engine import sweep
from ccrl_ros.studies import sweep as sweep_cli
from ccrl_ros.errors import ConfigError
from conftest import wait_until

distributed = pytest.importorskip('distributed')

from test_sweep import (ENGINE, Stop, assert_same_results, small_plan,  # noqa: E402
                        stop_after)

# The scheduler's HTTP server (loopback too) tries port 8787 first and takes another one when
# a second cluster (here, or another user's) holds it.
pytestmark = pytest.mark.filterwarnings('ignore:Port 8787 is already in use:UserWarning')


@pytest.fixture(scope='module')
def scheduler() -> Iterator[str]:
    """The address of a two-worker cluster on 127.0.0.1, closed after the module."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host='127.0.0.1', dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith('tcp://127.0.0.1:')
        yield cluster.scheduler_address


def plan() -> sweep.SweepPlan:
    """Every method on both worlds, 88 sessions; in chunks of 3 (34 chunks, two in flight on
    each worker, so results arrive out of order)."""
    return small_plan(worlds=['I', 'II'], replications=2, sessions=2, episodes=10)


@pytest.fixture(scope='module')
def local_run(tmp_path_factory) -> str:
    """The reference result: the same sweep on the local path."""
    out = str(tmp_path_factory.mktemp('local'))
    sweep_cli.run_sweep(plan(), out, engine=ENGINE, chunk=3, progress=False, report=False)
    return out


def test_dask_gives_the_local_rows(scheduler, local_run, tmp_path) -> None:
    out = str(tmp_path / 'dask')
    summary = sweep_cli.run_sweep(plan(), out, engine=ENGINE, chunk=3, progress=False,
                                  report=False, scheduler=scheduler)
    assert summary.scheduler == scheduler and summary.chunks == 34
    assert summary.chunks_resumed == 0
    assert_same_results(local_run, out)
    assert not os.path.exists(os.path.join(out, 'parts'))
    # The sweep's client closed and released its chunks: none is left on the cluster.
    with distributed.Client(scheduler, set_as_default=False) as client:
        def left() -> list:
            return [k for k in client.who_has() if 'ccrl-chunk' in str(k)]
        wait_until(lambda: not left(), 10, 'no chunk left on the cluster', seen=left)


@pytest.mark.parametrize('first', ['dask', 'local'])
def test_dask_resumes_an_interrupted_sweep(first, scheduler, local_run, tmp_path,
                                           monkeypatch) -> None:
    """Interrupted after 5 chunks (on the cluster or here), resumed on the cluster: the
    finished chunks are not run again and the result equals the uninterrupted one."""
    out = str(tmp_path / 'cut')
    with monkeypatch.context() as m:
        stored = stop_after(m, 5)
        with pytest.raises(Stop):
            sweep_cli.run_sweep(plan(), out, engine=ENGINE, chunk=3, progress=False,
                                report=False, scheduler=scheduler if first == 'dask' else None)
    assert len(stored) == 5 and not os.path.exists(os.path.join(out, 'sessions.parquet'))
    # Every chunk the resumed run stores went through this client: count them.
    resumed = stop_after(monkeypatch, 10 ** 6)
    summary = sweep_cli.run_sweep(plan(), out, engine=ENGINE, progress=False, report=False,
                                  scheduler=scheduler, resume=True)
    assert sorted(resumed) == sorted(set(range(34)) - set(stored))
    assert (summary.chunks, summary.chunk_size, summary.chunks_resumed) == (34, 3, 5)
    assert_same_results(local_run, out)


def test_unreachable_scheduler_is_one_line(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(sweep.run, 'CONNECT_TIMEOUT', 1.0)
    with pytest.raises(ConfigError, match=r'scheduler: cannot connect to .tcp://127.0.0.1:9.')\
            as info:
        sweep_cli.run_sweep(plan(), str(tmp_path / 'o'), engine=ENGINE, chunk=3, progress=False,
                            report=False, scheduler='tcp://127.0.0.1:9')
    assert '\n' not in str(info.value)


def test_cli_scheduler_option(scheduler, local_run, tmp_path, capsys) -> None:
    """``ccrl sweep CONFIG --scheduler ADDRESS`` runs on the cluster."""
    from ccrl_ros import cli
    config = tmp_path / 's.yaml'
    data = dict(plan().mapping)
    data.pop('learner'), data.pop('advisor'), data.pop('method'), data.pop('env')
    config.write_text(yaml.safe_dump(data))
    out = str(tmp_path / 'o')
    assert cli.main(['sweep', str(config), '--out', out, '--engine', ENGINE, '--chunk', '3',
                     '--scheduler', scheduler, '--quiet', '--no-report']) == 0
    assert f'on {scheduler}' in capsys.readouterr().out
    assert_same_results(local_run, out)


def test_cluster_without_workers_is_one_line(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setattr(sweep.run, 'WORKER_WAIT', 1.0)
    with distributed.LocalCluster(n_workers=0, processes=True, host='127.0.0.1',
                                  dashboard_address=None) as empty:
        with pytest.raises(ConfigError, match=r'scheduler: no worker joined tcp://127.0.0.1:'
                           r'\d+ within 1 s'):
            sweep_cli.run_sweep(plan(), str(tmp_path / 'o'), engine=ENGINE, chunk=3,
                                progress=False, report=False, scheduler=empty.scheduler_address)
    assert 'waiting for a worker to join' in capsys.readouterr().err
