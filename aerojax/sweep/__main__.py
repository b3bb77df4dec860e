"""`python -m aerojax.sweep`: the command line lives in aerojax.cli (sweep_main)."""

from aerojax import cli

if __name__ == "__main__":
    raise SystemExit(cli.sweep_main())
