#!/usr/bin/env bash
# The schemathesis CLI (PyPI) that tests/api_schemathesis.rs runs against the
# daemon's served OpenAPI document; idempotent.
set -euo pipefail
if ! command -v schemathesis >/dev/null 2>&1; then
    python3 -m pip install --quiet --disable-pip-version-check 'schemathesis>=4.1,<5'
    # pyenv and similar installs need their shims refreshed to expose the CLI.
    command -v pyenv >/dev/null 2>&1 && pyenv rehash || true
fi
schemathesis --version
