"""`python -m aerojax.evaluate`: the command line lives in aerojax.cli (evaluate_main)."""

from aerojax import cli

if __name__ == "__main__":
    raise SystemExit(cli.evaluate_main())
