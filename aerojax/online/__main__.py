"""`python -m aerojax.online`: the command line lives in aerojax.cli (online_main)."""

from aerojax import cli

if __name__ == "__main__":
    raise SystemExit(cli.online_main())
