"""What train and sweep print at the end: one line per run and the ranked settings table."""

from __future__ import annotations

from aerojax import grid, run


def print_summaries(summaries: list[dict], index=None) -> None:
    """One line per run: its settings, why and when it stopped, its final mean return (`index`: the
    runs' indices in the whole sweep, for a part of a multi-process one)."""
    for s in summaries:
        fr = "n/a" if s["final_mean_return"] is None else f"{s['final_mean_return']:.1f}"
        i = s["index"] if index is None else index[s["index"]]
        print(f"run {i:3d} {s['algo']:9s} lr {s['lr']:.0e} seed {s['seed']:3d}: "
              f"{s['stop_reason']} at {s['episodes']} episodes, final mean return {fr}")


def print_settings(rows: list[dict], static: tuple[str, ...] = ()) -> None:
    """The ranked settings table (rundir.settings_table rows), the varied values as columns
    (`static`: a grid's compile-time values first)."""
    varied = [*static, *(k for k in run.HYPER if len({r[k] for r in rows}) > 1)]

    def cell(v):
        number = isinstance(v, (int, float)) and not isinstance(v, bool)
        return f"{v:17.6g}" if number else f"{grid.value_text(v):>17s}"

    print("rank  eval  algo       lr     " + "".join(f"{k:>17s}" for k in varied)
          + "  seeds  final mean return [95 % CI]        eval steady RMSE (rad) [95 % CI]"
          + "  (CI: bootstrap over seeds)")
    for r in rows:
        print(f"{r['rank']:4d}  {r['eval_rank']:4d}  {r['algo']:9s}  {r['lr']:.0e}"
              + "".join(cell(r[k]) for k in varied)
              + f"  {r['seeds']:5d}  {r['final_mean_return']:9.2f} [{r['return_ci95_lo']:9.2f}, {r['return_ci95_hi']:9.2f}]"
              + f"   {r['final_eval_steady_rmse']:.4f} [{r['eval_ci95_lo']:.4f}, {r['eval_ci95_hi']:.4f}]")
