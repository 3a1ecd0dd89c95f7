"""Griffe extension (mkdocs.yml, ``extensions``): Sphinx roles in gearlib's docstrings render as
code, linked where the target is on the site.

The docstrings are read in a terminal (``help()``) as well as on the site, and many name other
objects the reStructuredText way, ``:class:`~gearlib.components.thermal.ConditionalHeatPort```.
Markdown has no roles, so before a docstring is parsed each role becomes an optional
cross-reference of mkdocs-autorefs: a link where the object is documented on the site, plain
code where it is not (an internal module), never a warning. A name without dots is looked up
beside the object (its class, then its module); ``~`` shows only the last part, as in Sphinx.
"""
from __future__ import annotations

import re

import griffe

ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|attr|data|obj|exc):`(~?)([\w.]+)`")


def _target(obj, name):
    if "." in name:
        return name
    scopes = [obj] + [p for p in (obj.parent, getattr(obj, "module", None)) if p is not None]
    for scope in scopes:
        try:
            if name in scope.members:
                return f"{scope.path}.{name}"
        except Exception:  # an alias that cannot be resolved: try the next scope
            continue
    return name


def convert(obj, text):
    def repl(m):
        tilde, name = m.groups()
        shown = name.rsplit(".", 1)[-1] if tilde else name
        return f'<autoref identifier="{_target(obj, name)}" optional><code>{shown}</code></autoref>'
    return ROLE.sub(repl, text)


class SphinxRoles(griffe.Extension):
    def on_object(self, *, obj, **kwargs):
        if obj.docstring is not None and ":" in obj.docstring.value:
            obj.docstring.value = convert(obj, obj.docstring.value)
