"""Where the tests find the reference data they share with the team.

The data live beside the repository, in ``<repository>/../shared/reference`` (CI has them there;
a user's clone does not). The repository root is the parent of ``tests/``, found from this file's
own location, so the tests do not depend on the machine, the user or the working directory.

A test that needs a file asks for it with :func:`require` (inside the test) or is marked with
:func:`needs` (the mark skips it before its fixtures run). Without the data such a test is
skipped, with the expected path in the reason, never an error; tests that do not need the data
are not affected.
"""
from __future__ import annotations

from pathlib import Path

import pytest

#: the repository root: the parent of tests/
REPO_ROOT = Path(__file__).resolve().parent.parent
#: the team's shared reference data, beside the repository
REFERENCE_DIR = REPO_ROOT.parent / "shared" / "reference"


def path(relative):
    """The path of a reference file (``relative`` to ``shared/reference``), existing or not."""
    return REFERENCE_DIR / relative


def missing_reason(relative):
    """Why a test needing ``relative`` is skipped when the file is not there."""
    what = "MSL reference data" if str(relative).startswith("msl/") else "reference data"
    return (f"{what} not found at ../shared/reference/{relative} (looked for "
            f"{path(relative)}): these tests run beside the team's shared/ folder")


def require(relative):
    """The path (a ``str``) of reference file ``relative``, or ``pytest.skip`` naming where it
    was expected."""
    p = path(relative)
    if not p.is_file():
        pytest.skip(missing_reason(relative))
    return str(p)


def needs(relative):
    """A ``skipif`` mark for tests that read reference file ``relative``."""
    return pytest.mark.skipif(not path(relative).is_file(), reason=missing_reason(relative))
