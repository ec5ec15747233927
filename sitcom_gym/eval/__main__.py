"""``python -m sitcom_gym.eval`` = ``sitcom-eval``."""

from .cli import main

if __name__ == "__main__":
    raise SystemExit(main())
