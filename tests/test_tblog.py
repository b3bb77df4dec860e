"""TensorBoard logs (aerojax.tblog) through tensorboardX's public API only: the hparams records land
in each run's own event file and read back as the run's settings."""

import ast
import pathlib
import struct

import numpy as np
import pytest

from aerojax import run, tblog, train

tbx = pytest.importorskip("tensorboardX")
from tensorboardX.proto import event_pb2, plugin_hparams_pb2  # noqa: E402

RUNS = [run.Run.make("baseline", 1e-3, 0, gamma=0.99), run.Run.make("reinforce", 1e-4, 2, gamma=0.999)]


def _events(logdir: pathlib.Path):
    """Every Event of the TFRecord event files in logdir (length, crc, Event, crc), in order."""
    for f in sorted(logdir.glob("events.out.tfevents.*")):
        data, i = f.read_bytes(), 0
        while i < len(data):
            (n,) = struct.unpack("<Q", data[i:i + 8])
            yield event_pb2.Event.FromString(data[i + 12:i + 12 + n])
            i += 12 + n + 4


def _write(logdir: pathlib.Path) -> None:
    logs = tblog.RunLogs(logdir, RUNS)
    logs.hparams()
    outs = np.arange(2 * 3 * len(train.OUTPUTS), dtype=float).reshape(2, 3, len(train.OUTPUTS))
    logs.episodes(0, outs)
    logs.evaluation(0, np.ones((2, len(train.EVAL_OUTPUTS))), np.full((2, len(train.EVAL_OUTPUTS)), 0.05))
    logs.close()


def test_hparams_are_in_each_runs_own_event_file_and_read_back(tmp_path, monkeypatch):
    # hparams() goes through no private method of the SummaryWriter (it used _get_file_writer)
    logs = tblog.RunLogs(tmp_path, RUNS)

    def private(self):
        raise AssertionError("tblog called SummaryWriter._get_file_writer")

    with monkeypatch.context() as m:
        m.setattr(tbx.SummaryWriter, "_get_file_writer", private)
        logs.hparams()
    logs.close()
    _write(tmp_path / "full")
    for i, r in enumerate(RUNS):
        d = tmp_path / "full" / tblog.run_name(i, r)
        assert all(p.is_file() for p in d.iterdir()), list(d.iterdir())  # no sub-run of add_hparams
        found, scalars = {}, set()
        for ev in _events(d):
            for v in ev.summary.value:
                if v.metadata.plugin_data.plugin_name == "hparams":
                    found[v.tag] = plugin_hparams_pb2.HParamsPluginData.FromString(v.metadata.plugin_data.content)
                else:
                    scalars.add(v.tag)
        assert set(found) == {"_hparams_/experiment", "_hparams_/session_start_info", "_hparams_/session_end_info"}
        start = found["_hparams_/session_start_info"].session_start_info.hparams
        assert {k: (x.string_value or x.number_value) for k, x in start.items()} == tblog.hparams_of(r)
        exp = found["_hparams_/experiment"].experiment
        assert [h.name for h in exp.hparam_infos] == list(tblog.hparams_of(r))
        assert [m.name.tag for m in exp.metric_infos] == list(tblog.METRICS)
        assert set(tblog.METRICS) <= scalars  # every metric of the table is a scalar of the run


def test_tensorboard_reads_the_hparams_table(tmp_path):
    """With TensorBoard itself installed (the viewer), its event reader finds the same records."""
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing import event_accumulator
    from tensorboard.plugins.hparams import plugin_data_pb2

    _write(tmp_path)
    for i, r in enumerate(RUNS):
        acc = event_accumulator.EventAccumulator(str(tmp_path / tblog.run_name(i, r)))
        acc.Reload()
        content = acc.PluginTagToContent("hparams")
        start = plugin_data_pb2.HParamsPluginData.FromString(content["_hparams_/session_start_info"])
        assert {k: (x.string_value or x.number_value) for k, x in start.session_start_info.hparams.items()} \
            == tblog.hparams_of(r)
        assert [e.value for e in acc.Scalars("eval/fl_steady_rmse")] == [pytest.approx(0.05)]  # float32


def test_tblog_calls_no_underscore_prefixed_tensorboardX_api():
    tree = ast.parse(pathlib.Path(tblog.__file__).read_text())
    private = [n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)
               and n.attr.startswith("_") and not (n.attr.startswith("__") and n.attr.endswith("__"))]
    imported = [a.name for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and (n.module or "").startswith("tensorboardX")
                for a in n.names if a.name.startswith("_")]
    modules = [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)
               and any(part.startswith("_") for part in (n.module or "").split(".")) and n.module != "__future__"]
    assert not private and not imported and not modules, (private, imported, modules)
