"""``python -m train.v3_entries``: the checkout's entry point to :mod:`amr_gym.train.v3_entries`."""

from amr_gym.train.v3_entries import main

if __name__ == "__main__":
    raise SystemExit(main())
