"""Griffe extension of the API reference (``mkdocs.yml``): two conventions of this project.

* ``setup.cfg`` installs top-level folders inside the ``sitcom_gym`` namespace (``envs/`` as
  ``sitcom_gym.envs``, ``trainers/`` as ``sitcom_gym.trainers``). Griffe reads sources from disk
  and finds only ``sitcom_gym/``, so each mapped folder is loaded and attached to its parent
  package under its installed name: ``::: sitcom_gym.envs.dmc`` then resolves.
* Docstrings document parameters that go together on one line (``low, high: the bounds``).
  Google style has one name per entry, so such an entry is split into one entry per name, each
  with the shared description; griffe still warns about names the signature does not have.
* Docstrings name other objects with Sphinx roles (``:class:`~sitcom_gym.planning.base.Planner```)
  and end a line with ``::`` before an example. Markdown has neither: a role becomes inline code
  of the name (its last part after ``~``), and ``::`` becomes ``:``.
"""

from __future__ import annotations

import configparser
import re
from pathlib import Path

import griffe

ROOT = Path(__file__).resolve().parents[2]
_PARAMETER_SECTION = re.compile(r"^(Args|Arguments|Parameters|Params|Keyword Args|Other Parameters):\s*$")
_SPHINX_ROLE = re.compile(r":(?:class|func|meth|mod|attr|data|exc|obj):`(?P<short>~?)\.*(?P<target>[\w.]+)`")
_GROUPED_ENTRY = re.compile(r"^(?P<indent>\s+)(?P<names>\w+(?:\s*,\s*\w+)+)(?P<type>\s*\([^)]*\))?:(?P<rest>.*)$")


def mapped_packages(setup_cfg: Path = ROOT / "setup.cfg") -> dict[str, Path]:
    """Installed dotted name -> folder, for the packages whose folder is not where the name says."""
    parser = configparser.ConfigParser()
    parser.read(setup_cfg)
    package_dir = {}
    for line in parser.get("options", "package_dir", fallback="").splitlines():
        if "=" in line:
            name, folder = (part.strip() for part in line.split("=", 1))
            package_dir[name] = ROOT / folder
    mapped = {}
    for name, folder in package_dir.items():
        parent, _, leaf = name.rpartition(".")
        if parent and folder != package_dir.get(parent, ROOT / parent.replace(".", "/")) / leaf:
            mapped[name] = folder
    return mapped


def split_grouped_parameters(text: str) -> str:
    """The docstring ``text`` with each ``a, b: description`` parameter entry split into one per name."""
    lines, out = text.splitlines(), []
    in_parameters, entry_indent, i = False, None, 0
    while i < len(lines):
        line = lines[i]
        i += 1
        if line.strip() and not line[0].isspace():  # a section title or prose ends a section
            in_parameters, entry_indent = bool(_PARAMETER_SECTION.match(line)), None
        elif in_parameters and line.strip() and entry_indent is None:
            entry_indent = len(line) - len(line.lstrip())
        match = _GROUPED_ENTRY.match(line) if in_parameters else None
        if match is None or len(match["indent"]) != entry_indent:
            out.append(line)
            continue
        continuation = []
        while i < len(lines) and lines[i].strip() and len(lines[i]) - len(lines[i].lstrip()) > entry_indent:
            continuation.append(lines[i])
            i += 1
        for name in re.split(r"\s*,\s*", match["names"]):
            out.append(f"{match['indent']}{name}{match['type'] or ''}:{match['rest']}")
            out.extend(continuation)
    return "\n".join(out)


def markdown_from_sphinx(text: str) -> str:
    """The docstring ``text`` with Sphinx roles as inline code and ``::`` line ends as ``:``."""
    def code(match: re.Match) -> str:
        target = match["target"]
        return f"`{target.rsplit('.', 1)[-1] if match['short'] else target}`"

    return re.sub(r"::$", ":", _SPHINX_ROLE.sub(code, text), flags=re.MULTILINE)


class ProjectConventions(griffe.Extension):
    """Attaches the folders of :func:`mapped_packages`; rewrites docstrings into Google-style Markdown."""

    def on_package(self, *, pkg: griffe.Module, loader: griffe.GriffeLoader, **kwargs) -> None:
        for name, folder in mapped_packages().items():
            parent_path, _, leaf = name.rpartition(".")
            if parent_path.split(".")[0] != pkg.name or not (folder / "__init__.py").is_file():
                continue
            parent = pkg if parent_path == pkg.name else pkg.get_member(parent_path.split(".", 1)[1])
            module = loader.load(folder)
            loader.modules_collection.del_member(module.name)  # it lives under its installed name only
            module.name = leaf
            parent.set_member(leaf, module)

    # griffe < 2 names the same event on_package_loaded.
    on_package_loaded = on_package

    def on_instance(self, *, obj: griffe.Object, **kwargs) -> None:
        if obj.docstring is not None:  # functions, and classes that document their __init__
            obj.docstring.value = markdown_from_sphinx(split_grouped_parameters(obj.docstring.value))
