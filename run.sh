#!/usr/bin/env bash
# One-command set-up and run. Usage: ./run.sh main | test [pytest args...] | lock
# Creates .venv (or $AMR_GYM_VENV) on first use and installs the project into it, every
# package at the version pinned in constraints.txt (the lock file; ./run.sh lock
# regenerates it from a fresh, unpinned install).
set -euo pipefail
cd "$(dirname "$0")"
venv="${AMR_GYM_VENV:-.venv}"
lock=(-c constraints.txt)

setup() {
    if [ ! -x "$venv/bin/python" ]; then
        python3 -m venv "$venv"
    fi
    # shellcheck disable=SC1091
    . "$venv/bin/activate"
    python -m pip install -q --disable-pip-version-check --upgrade pip
    # The CPU build of PyTorch first: a bare torch requirement would pull a CUDA build.
    python -m pip install -q --disable-pip-version-check "${lock[@]}" "torch==2.13.0"
    python -m pip install -q --disable-pip-version-check "${lock[@]}" \
        -e ".[train,video,stats,ray,dev]"
}

case "${1:-}" in
    main)
        shift
        setup
        # v3 on a pool of one process per CPU (--workers auto): the same files as one.
        amr-gym leaderboard "$@"
        amr-gym leaderboard "$@" --protocol v3 --workers auto
        ;;
    test)
        shift
        setup
        python -m pytest "$@"
        ;;
    lock)
        # A fresh environment without the pins, then its versions become the pins.
        venv="$(mktemp -d)/venv"
        lock=()
        setup
        python -m pip install -q --disable-pip-version-check -e ".[docs]"  # CI's extra too
        python -m amr_gym.utils.environment > constraints.txt.tmp
        mv constraints.txt.tmp constraints.txt
        rm -rf "$(dirname "$venv")"
        ;;
    *)
        echo "usage: ./run.sh main | test [args...] | lock" >&2
        exit 2
        ;;
esac
