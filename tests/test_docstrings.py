"""Every public function documents its parameters (Args:) and its result (Returns:)."""

from __future__ import annotations

import importlib
import inspect

MODULES = ["optarm", "optarm.ik", "optarm.trajectory", "optarm.simulate", "optarm.codegen",
           "optarm.collision", "optarm.robot", "optarm.compile", "optarm.experiments",
           "optarm.study", "optarm.viz", "optarm.plots", "optarm.symbolic", "optarm.rotations"]


def missing_sections() -> list[tuple[str, str, str]]:
    """(section, module, name) of each public function whose docstring lacks a section."""
    missing = []
    seen = set()
    for m in MODULES:
        mod = importlib.import_module(m)
        for name in getattr(mod, "__all__", []):
            obj = getattr(mod, name, None)
            if not inspect.isfunction(obj) or id(obj) in seen:
                continue
            seen.add(id(obj))
            doc = inspect.getdoc(obj) or ""
            sig = inspect.signature(obj)
            params = [p for p in sig.parameters if p not in ("self", "cls")]
            if params and "Args:" not in doc:
                missing.append(("Args", m, name))
            if (sig.return_annotation not in (None, "None", inspect.Signature.empty)
                    and "Returns:" not in doc and "Yields:" not in doc):
                missing.append(("Returns", m, name))
    return missing


def test_public_functions_document_args_and_returns():
    missing = missing_sections()
    if missing:
        print(f"{len(missing)} missing docstring section(s):")
        for section, module, name in missing:
            print(f"  {section}: {module}.{name}")
    assert not missing, "missing docstring sections: " + ", ".join(
        f"{section} of {module}.{name}" for section, module, name in missing)


def test_ik_solve_documents_the_defaults_of_every_method_from_its_options_class():
    import dataclasses

    from optarm import ik
    from optarm.ik.solvers import METHODS

    doc = ik.solve.__doc__
    for name, method in METHODS.items():
        line = next(x for x in doc.splitlines() if f"``{name}``" in x)
        for field in dataclasses.fields(method.options_type):
            if field.default is not dataclasses.MISSING and field.init:
                assert f"{field.name}={field.default!r}" in line, (name, field.name)
