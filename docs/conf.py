"""Sphinx configuration of synergysim's documentation.

Build: ``python -m sphinx -W -b html docs docs/_build/html`` (warnings are errors).

Pages written from the code at build time (not kept in git; ``docs/.gitignore``), so they cannot
drift from it:

- the API pages (``docs/api/*.rst``), from each subpackage's ``__all__`` and, per public module,
  the names its package does not export (``_write_api_pages``): a name added to ``__all__`` is
  documented without editing anything here, a name removed leaves no dead page;
- the configuration reference (``guide/configuration_keys.rst.inc``) from :mod:`synergysim.schema`;
- the calibration's bounds (``guide/calibration_bounds.rst.inc``) from
  :data:`synergysim.calibration.BOUNDS`;
- the command-line reference (``guide/cli_reference.rst.inc``): every command's ``--help``.

The gallery (``examples/plot_*.py``) runs on every build; a failing example fails it.
"""

from __future__ import annotations

import importlib
import inspect
import os
import pkgutil
import re
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT / "src"))  # the checkout's code wins over an installed copy
os.environ.setdefault("MPLBACKEND", "Agg")

import synergysim  # noqa: E402

project = "synergysim"
author = "the synergysim authors"
copyright = "synergysim authors; MIT licence"
release = version = synergysim.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "sphinx_gallery.gen_gallery",
]

templates_path = ["_templates"]
exclude_patterns = ["_build", "generated/*.examples", "auto_examples/*.ipynb", "auto_examples/*.py",
                    "auto_examples/*.zip", "auto_examples/*.json", "auto_examples/*.md5",
                    "auto_examples/*.pickle", "sg_execution_times.rst"]
root_doc = "index"
default_role = "obj"
nitpicky = False
suppress_warnings = ["config.cache"]  # sphinx-gallery's callables in the config are not picklable

html_theme = "pydata_sphinx_theme"
html_title = f"synergysim {release}"
html_theme_options = {
    # a collapsed sidebar keeps the build of ~600 pages fast (pydata renders it on every page)
    "collapse_navigation": True,
    "navigation_depth": 2,
    "show_toc_level": 2,
    "navbar_align": "left",
    "secondary_sidebar_items": ["page-toc"],
}
html_static_path: list[str] = []
html_last_updated_fmt = None

# -- autodoc / autosummary / numpydoc --------------------------------------------------------------
autosummary_generate = True
autosummary_imported_members = True
autodoc_typehints = "none"  # numpydoc's "Parameters" say the types; signatures stay readable
autodoc_mock_imports: list[str] = []
# A class page documents its methods inline (``:members:`` in _templates/autosummary/class.rst);
# numpydoc's own member tables would list them twice, and its validation is off (the docstrings'
# rST errors still fail the -W build).
numpydoc_show_class_members = False
numpydoc_show_inherited_class_members = False
numpydoc_class_members_toctree = False
numpydoc_attributes_as_param_list = True
numpydoc_xref_param_type = False
numpydoc_validation_checks: set[str] = set()

# -- sphinx-gallery ---------------------------------------------------------------------------------
sphinx_gallery_conf = {
    "examples_dirs": str(ROOT / "examples"),
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",  # every plot_*.py runs during the build
    "download_all_examples": False,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "matplotlib_animations": False,
    "abort_on_example_error": True,
    "show_memory": False,
    "reset_modules": ("matplotlib",),
    "capture_repr": ("_repr_html_",),
    "image_scrapers": ("matplotlib",),
    "min_reported_time": 1,
    "write_computation_times": False,
}

# -- the API pages, from __all__ --------------------------------------------------------------------
#: Modules with no page: the command line's (documented by ``--help`` and the README).
SKIP_MODULES = {"synergysim.cli"}
#: (module, title, one line) per API page, in the pipeline's order.
API_PAGES = [
    ("synergysim", "synergysim", "the top-level names: reading, the one data type, the study run"),
    ("synergysim.recording", "synergysim.recording", "the Recording type and the muscle names"),
    ("synergysim.io", "synergysim.io", "one reader per format, the study folder"),
    ("synergysim.task", "synergysim.task", "the task: joint, direction, channels"),
    ("synergysim.emg", "synergysim.emg", "trials, cut-off, filters, features, activations, analysis"),
    ("synergysim.synergies", "synergysim.synergies", "NMF synergies, VAF, rank choice, similarity"),
    ("synergysim.model", "synergysim.model", "the OpenSim knee, user models, channel maps"),
    ("synergysim.protocol", "synergysim.protocol", "isometric torque, the counter-torque protocol"),
    ("synergysim.evolve", "synergysim.evolve", "GA, CMA-ES, static optimisation, the solution space"),
    ("synergysim.calibration", "synergysim.calibration", "per-subject calibration to the dynamometer"),
    ("synergysim.closed_loop", "synergysim.closed_loop", "the NEST spinal circuit and the lockstep loop"),
    ("synergysim.simulation", "synergysim.simulation", "the synthetic study with its ground truth"),
    ("synergysim.study", "synergysim.study", "batch runs of the whole pipeline"),
    ("synergysim.report", "synergysim.report", "the HTML report from a results folder"),
    ("synergysim.schema", "synergysim.schema", "the study configuration's schema"),
    ("synergysim.errors", "synergysim.errors", "the one exception type for bad input"),
]


def public_names(modname: str) -> list[str]:
    """A module's public names: its ``__all__``, else what it defines without a leading underscore."""
    module = importlib.import_module(modname)
    names = getattr(module, "__all__", None)
    if names is None:
        names = [name for name, obj in vars(module).items()
                 if not name.startswith("_") and not inspect.ismodule(obj)
                 and getattr(obj, "__module__", modname) == modname
                 and (inspect.isclass(obj) or inspect.isfunction(obj) or name.isupper())]
    return sorted(dict.fromkeys(names), key=lambda n: (not n[:1].isupper() or n.isupper(), n.lower()))


def _kind(obj) -> str:
    if inspect.isclass(obj):
        return "class"
    if callable(obj):
        return "function"
    return "data"


def _home(obj) -> str | None:
    """The API page an object is documented on: the longest page module its ``__module__`` is in."""
    where = getattr(obj, "__module__", None) or ""
    pages = [m for m, _, _ in API_PAGES if where == m or where.startswith(m + ".")]
    return max(pages, key=len) if pages else None


def _submodules(modname: str) -> list[str]:
    """The public modules of a package (no leading underscore; not the command line's)."""
    module = importlib.import_module(modname)
    if not hasattr(module, "__path__") or modname == "synergysim":
        return []
    return [f"{modname}.{info.name}" for info in pkgutil.iter_modules(module.__path__)
            if not info.name.startswith("_") and f"{modname}.{info.name}" not in SKIP_MODULES]


def _page(modname: str, title: str, line: str | None, names: list[str], owner: dict[int, str],
          modules: list[str]) -> str:
    """One API page: the module's docstring, its classes and functions (autosummary stubs), its
    constants, the names documented on another page (links), and its submodules' pages."""
    module = importlib.import_module(modname)
    groups: dict[str, list[str]] = {"class": [], "function": [], "data": [], "elsewhere": []}
    for name in names:
        obj = getattr(module, name)
        kind = _kind(obj)
        if kind != "data" and owner[id(obj)] != f"{modname}.{name}":
            groups["elsewhere"].append(owner[id(obj)])
        else:
            groups[kind].append(name)
    page = [f"``{title}``", "=" * (len(title) + 4), ""] + ([f"*{line}*", ""] if line else [])
    page += [f".. automodule:: {modname}", "   :no-members:"]
    if any(name == modname.rsplit(".", 1)[-1] for name in _exported_by(modname.rsplit(".", 1)[0])):
        page.append("   :no-index:")  # a module named as a function of its package (synergies.vaf)
    page += ["", f".. currentmodule:: {modname}", ""]
    for kind, heading in (("class", "Classes"), ("function", "Functions")):
        if groups[kind]:
            # the stubs come from _templates/autosummary/{class,function}.rst (by object type)
            page += [heading, "-" * len(heading), "", ".. autosummary::", "   :toctree: ../generated/",
                     "   :nosignatures:", ""] + [f"   {name}" for name in groups[kind]] + [""]
    if groups["data"]:
        page += ["Constants and tables", "--------------------", ""]
        for name in groups["data"]:
            page += [f".. autodata:: {name}", "   :no-value:", ""]
    if groups["elsewhere"]:
        heading = "Also here" if modname in dict((m, t) for m, t, _ in API_PAGES) else "Documented with the package"
        page += [heading, "-" * len(heading), ""]
        page += [f"- :obj:`~{full}` (``{full}``)" for full in groups["elsewhere"]] + [""]
    if modules:
        page += ["Modules", "-------", "", ".. toctree::", "   :maxdepth: 1", ""] + [f"   {m}" for m in modules] + [""]
    return "\n".join(page)


def _exported_by(package: str) -> list[str]:
    module = importlib.import_module(package)
    return list(getattr(module, "__all__", ()))


def _write(path: Path, text: str) -> None:
    if not path.exists() or path.read_text() != text:
        path.write_text(text)


def _write_api_pages() -> None:
    api = HERE / "api"
    api.mkdir(exist_ok=True)
    listed = {m: public_names(m) for m, _, _ in API_PAGES}
    # A class or function exported by two packages is documented once, on its home page (or the
    # first page listing it) and pointed to from the others.
    owner: dict[int, str] = {}
    for modname, names in listed.items():
        module = importlib.import_module(modname)
        for name in names:
            obj = getattr(module, name)
            if _kind(obj) == "data":
                continue
            home = _home(obj)
            if home in listed and name in listed[home] and getattr(importlib.import_module(home), name) is obj:
                owner.setdefault(id(obj), f"{home}.{name}")
            else:
                owner.setdefault(id(obj), f"{modname}.{name}")
    # Then every public module of the packages: what its package does not export is documented on
    # the module's own page.
    modules = {m: _submodules(m) for m, _, _ in API_PAGES}
    module_names: dict[str, list[str]] = {}
    for package, children in modules.items():
        for child in children:
            module = importlib.import_module(child)
            explicit = hasattr(module, "__all__")
            names = [n for n in public_names(child) if explicit or _kind(getattr(module, n)) != "data"]
            for name in names:
                obj = getattr(module, name)
                if _kind(obj) != "data":
                    owner.setdefault(id(obj), f"{child}.{name}")
            module_names[child] = names
    index = ["API reference", "=============", "",
             "Every public name of every subpackage, generated from the packages' ``__all__`` (and",
             "each public module's names the package does not export, on the module's page) and their",
             "numpydoc docstrings. Angles are in degrees, torques in N·m, activations in [0, 1]",
             "(:doc:`../guide/conventions`).", "", ".. toctree::", "   :maxdepth: 1", ""]
    for modname, title, line in API_PAGES:
        _write(api / f"{modname}.rst", _page(modname, title, line, listed[modname], owner, modules[modname]))
        index.append(f"   {modname}")
        for child in modules[modname]:
            _write(api / f"{child}.rst", _page(child, child, None, module_names[child], owner, []))
    _write(api / "index.rst", "\n".join(index) + "\n")


def _escape_bars(text: str) -> str:
    """``|x|`` (an absolute value in prose) would be an undefined rST substitution: escape the bars
    outside inline literals, leaving tables and line blocks alone; inside a literal, a ". " gets a
    zero-width space so that autosummary does not end the summary sentence there."""
    stripped = text.lstrip()
    if stripped == "|" or stripped.startswith(("| ", "+-", "+=")):
        return text
    parts = text.split("``")
    for i in range(0, len(parts), 2):  # the even parts are outside ``literals``
        parts[i] = re.sub(r"\|", r"\\|", parts[i]) if parts[i].count("|") >= 2 else parts[i]
    for i in range(1, len(parts), 2):  # inside: ". " is no sentence end for autosummary's summary line
        parts[i] = parts[i].replace(". ", ".\u200b ")
    return "``".join(parts)


def _process_docstring(app, what, name, obj, options, lines):
    lines[:] = [_escape_bars(line) for line in lines]


def setup(app):
    # Before numpydoc (priority 500) turns the docstring into rST.
    app.connect("autodoc-process-docstring", _process_docstring, priority=100)


def _toml(value) -> str:
    if value is None:
        return "(unset)"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + "}"
    return repr(value)


def _write_configuration_reference() -> None:
    """``guide/configuration_keys.rst``: every ``[section] key`` of :mod:`synergysim.schema`, its
    type, default, range or choices and its line of documentation, one table per section."""
    from synergysim import schema

    lines = []
    for section, about in schema.SECTIONS.items():
        title = f"[{section}]"
        lines += [title, "~" * len(title), "", about[:1].upper() + about[1:] + ".", "",
                  ".. list-table::", "   :header-rows: 1", "   :widths: 18 14 16 52", "",
                  "   * - key", "     - type", "     - default", "     - meaning"]
        for key in schema.section_keys(section):
            limits = key.range_text() or ""
            if key.choices:
                limits = "one of " + ", ".join(f"``{_toml(c)}``" for c in key.choices)
            if key.also:
                limits += (", or " if limits else "or ") + ", ".join(f"``{_toml(a)}``" for a in key.also)
            doc = key.doc.replace("|", "\\|").replace("*", "\\*")
            lines += [f"   * - ``{key.name}``", f"     - {' or '.join(key.kinds)}", f"     - ``{_toml(key.default)}``",
                      f"     - {doc}" + (f" ({limits})" if limits else "")]
        lines.append("")
    text = "\n".join(lines)
    target = HERE / "guide" / "configuration_keys.rst.inc"
    if not target.exists() or target.read_text() != text:
        target.write_text(text)


def _write_calibration_bounds() -> None:
    """``guide/calibration_bounds.rst.inc``: what the calibration fits and within which bounds, from
    :data:`synergysim.calibration.BOUNDS` and :data:`~synergysim.calibration.MUSCLE_GROUPS`."""
    from synergysim import calibration

    lines = [".. list-table::", "   :header-rows: 1", "   :widths: 22 10 10 58", "",
             "   * - parameter", "     - low", "     - high", "     - source of the bounds"]
    for name, (low, high, source) in calibration.BOUNDS.items():
        lines += [f"   * - ``{name}``", f"     - {low:g}", f"     - {high:g}", f"     - {source}"]
    lines += ["", "Muscle groups (``strength:<group>`` and the length scales of a group):", ""]
    lines += [f"- ``{group}``: {', '.join(channels)}" for group, channels in calibration.MUSCLE_GROUPS.items()]
    text = "\n".join(lines) + "\n"
    target = HERE / "guide" / "calibration_bounds.rst.inc"
    if not target.exists() or target.read_text() != text:
        target.write_text(text)


def _write_cli_reference() -> None:
    """``guide/cli_reference.rst.inc``: every command's ``--help``, from the click commands."""
    import click

    from synergysim.cli import cli

    width = 100
    lines: list[str] = []

    def visit(command, path: list[str], parent) -> None:
        context = click.Context(command, info_name=path[-1], parent=parent, terminal_width=width,
                                max_content_width=width)
        if path[1:]:
            title = " ".join(path)
            lines.extend([f"``{title}``", "~" * (len(title) + 4), "", ".. code-block:: text", ""])
            lines.extend(f"   {line}".rstrip() for line in command.get_help(context).splitlines())
            lines.append("")
        if isinstance(command, click.Group):
            for name in command.list_commands(context):
                visit(command.get_command(context, name), [*path, name], context)

    visit(cli, ["synergysim"], None)
    _write(HERE / "guide" / "cli_reference.rst.inc", "\n".join(lines) + "\n")


# Written when the configuration is read, before Sphinx looks for source files and autosummary
# writes its stubs.
_write_api_pages()
_write_configuration_reference()
_write_calibration_bounds()
_write_cli_reference()
