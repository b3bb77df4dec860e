"""The command lines of aerojax: thin layers that parse flags, print, and call the library.

`python -m aerojax.train`, `python -m aerojax.sweep`, `python -m aerojax.evaluate` and
`python -m aerojax.export` are the `__main__` modules of those packages, each one line that calls
`train_main`, `sweep_main`, `evaluate_main` or `export_main` here; `python -m aerojax` lists them.
Library modules never import this package.

    flags       the flags derived from the config dataclasses, one-line errors
    training    train and sweep, every layout through aerojax.api.train
    evaluation  evaluate and export (aerojax.evaluate, aerojax.compensators, aerojax.export)
    online      learning online in the real-time loop (aerojax.online)

Every bad value ends the program before any compilation with exit status 2 and one line on
stderr: `error: --FLAG: got VALUE; expected WHAT`.
"""

from aerojax.cli.evaluation import evaluate_main, export_main
from aerojax.cli.online import online_main
from aerojax.cli.training import sweep_main, train_main

__all__ = ["evaluate_main", "export_main", "online_main", "sweep_main", "train_main"]
