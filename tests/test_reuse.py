"""Chunk programs exported once and reused across processes (aerojax.reuse): the same bits as the
traced program, read back instead of traced, a new key for any change of what they depend on."""

import numpy as np
import jax
import pytest

from aerojax import grid, reuse, run, schedule

CFG = run.TrainConfig(episodes=20, chunk=10, eval_every=10)
RUNS = grid.grid(["baseline", "reinforce"], [1e-3, 1e-4], 1)


def _chunk(program, critic):
    mesh = schedule.make_mesh(2)
    st = schedule.init_host_state(CFG, [r for r in RUNS if (r["algo"] == "baseline") == critic], 2)
    return program(schedule.place(st, mesh), run.numbers(CFG))


@pytest.mark.slow
@pytest.mark.parametrize("critic", [True, False])
def test_the_exported_program_is_the_traced_one_bit_for_bit_and_is_read_back(tmp_path, critic):
    jitted = schedule.chunk_program(CFG, 2, critic=critic)[0]
    ref_state, ref_out = _chunk(jitted, critic)
    first = reuse.Reused(jitted, ("chunk", CFG, critic, 2), tmp_path)
    state, out = _chunk(first, critic)
    assert first.loaded == 0 and len(list(tmp_path.glob("*.jaxexport"))) == 1
    again = reuse.Reused(jitted, ("chunk", CFG, critic, 2), tmp_path)  # as a later process would
    state2, out2 = _chunk(again, critic)
    assert again.loaded == 1
    for got_state, got_out in ((state, out), (state2, out2)):
        np.testing.assert_array_equal(np.asarray(got_out), np.asarray(ref_out))
        assert jax.tree.structure(got_state) == jax.tree.structure(ref_state)
        for a, b in zip(jax.tree.leaves(got_state), jax.tree.leaves(ref_state)):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_the_key_changes_with_the_configuration_the_shapes_and_the_source(monkeypatch):
    leaves = [jax.ShapeDtypeStruct((4, 3), np.float32)]
    base = reuse.key_of(("chunk", CFG, True, 2), leaves)
    assert reuse.key_of(("chunk", CFG, True, 2), leaves) == base
    assert reuse.key_of(("chunk", run.TrainConfig(episodes=21, chunk=10, eval_every=10), True, 2), leaves) != base
    assert reuse.key_of(("chunk", CFG, False, 2), leaves) != base
    assert reuse.key_of(("chunk", CFG, True, 2), [jax.ShapeDtypeStruct((6, 3), np.float32)]) != base
    monkeypatch.setattr(reuse, "source_hash", lambda: "another version of the package")
    assert reuse.key_of(("chunk", CFG, True, 2), leaves) != base


def test_the_key_names_the_learner_and_the_host_switches_reuse(monkeypatch, tmp_path):
    """The scheduler keys a program by its learner (learners.get's name), and reuses programs only
    when the host setting (HostConfig.reuse) says so, unless $AEROJAX_REUSE overrides it."""
    leaves = [jax.ShapeDtypeStruct((4, 3), np.float32)]
    assert reuse.key_of(("chunk", CFG, False, 2, "pg"), leaves) != reuse.key_of(("chunk", CFG, False, 2, "sac"), leaves)
    monkeypatch.delenv("AEROJAX_REUSE", raising=False)
    assert reuse.reuse_enabled() and reuse.reuse_enabled(True) and not reuse.reuse_enabled(False)
    monkeypatch.setenv("AEROJAX_REUSE", "0")
    assert not reuse.reuse_enabled(True)
    monkeypatch.setenv("AEROJAX_REUSE", "1")
    assert reuse.reuse_enabled(False)
    monkeypatch.delenv("AEROJAX_REUSE")
    monkeypatch.setenv("AEROJAX_CACHE", str(tmp_path))
    for algo, learner in (("baseline", "pg"), ("reinforce", "pg"), ("sac", "sac")):
        on = schedule.Packed(CFG, grid.grid([algo], [1e-3], 1), 2, 16)._program(algo)
        off = schedule.Packed(CFG, grid.grid([algo], [1e-3], 1), 2, 16, reuse_programs=False)._program(algo)
        assert on.key == ("chunk", run.program_config(CFG), algo == "baseline", 2, learner) and on.directory is not None
        assert off.directory is None


def test_without_a_directory_or_with_a_torn_file_nothing_is_wrong(tmp_path):
    calls = []

    def jitted(state):
        calls.append(1)
        return state, state["x"] * 2

    plain = reuse.Reused(jitted, "k", None)
    assert plain({"x": 1})[1] == 2 and calls == [1]  # called as it is
    f = jax.jit(lambda s: (s, s["x"] * 2.0))
    x = {"x": np.arange(3, dtype=np.float32)}
    k = reuse.key_of("k", jax.tree.leaves(x))
    (tmp_path / f"{k}.jaxexport").write_bytes(b"torn")
    r = reuse.Reused(f, "k", tmp_path)
    np.testing.assert_array_equal(r(x)[1], [0.0, 2.0, 4.0])
    assert r.loaded == 0 and (tmp_path / f"{k}.jaxexport").stat().st_size > 100  # exported again
