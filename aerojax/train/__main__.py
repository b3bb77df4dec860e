"""`python -m aerojax.train`: the command line lives in aerojax.cli (train_main)."""

from aerojax import cli

if __name__ == "__main__":
    raise SystemExit(cli.train_main())
