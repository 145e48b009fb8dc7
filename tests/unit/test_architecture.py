"""The package's shape: no import cycles (the layers themselves: `lint-imports`, pyproject)."""

from __future__ import annotations

import pytest


def test_no_module_imports_itself_back_through_others():
    """Every import, lazy ones inside functions included, goes one way: no module reaches
    back to a module that imports it (TYPE_CHECKING-only imports are not run and not
    counted)."""
    grimp = pytest.importorskip("grimp", reason="grimp comes with import-linter (test extra)")
    graph = grimp.build_graph("kneetribo", exclude_type_checking_imports=True)
    cycles = sorted(
        {tuple(sorted((a, b))) for a in graph.modules
         for b in graph.find_modules_directly_imported_by(a)
         if graph.chain_exists(importer=b, imported=a)})
    assert cycles == []
