"""The docs cannot drift from the code: every command, flag, file, test and link they name exists.

Scans README.md, CHANGELOG.md and docs/*.md. Independent of the code's own idea of itself: the
flags are taken from the argparse parser the console script uses (what ``--help`` prints), the
paths from the file system, the tests from their source, the anchors from the headings.
"""
from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").glob("*.md"))]
TOP = ("fmu_src/", "cosim/", "tests/", "bench/", "examples/", "docs/", "modelica/", ".ci/")
# paths that are written by a run, not shipped (the docs name them as outputs)
OUTPUTS = ("out/", "DIR/", "~/", "resources/", "binaries/", "env/")


def _code_spans(text: str) -> list[str]:
    """Inline code spans and the lines of fenced blocks."""
    spans = []
    for block in re.findall(r"```[^\n]*\n(.*?)```", text, flags=re.S):
        spans.extend(block.splitlines())
    text = re.sub(r"```[^\n]*\n.*?```", "", text, flags=re.S)
    spans.extend(re.findall(r"`([^`\n]+)`", text))
    return spans


def _subcommands():
    import argparse

    from railcosim.cli import build_parser

    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return {name: {s for a in p._actions for s in a.option_strings} for name, p in action.choices.items()}


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading."""
    s = re.sub(r"[`*]", "", heading.strip().lower())
    s = re.sub(r"[^\w\- ]", "", s)
    return s.replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = re.sub(r"```.*?```", "", path.read_text(), flags=re.S)
    return {_slug(h) for h in re.findall(r"^#+ (.+)$", text, flags=re.M)}


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_commands_and_flags_exist(doc):
    subs = _subcommands()
    bad = []
    for span in _code_spans(doc.read_text()):
        for m in re.finditer(r"(?:^|[\s/])curvedrail ([a-z-]+)((?:\s+[^|#]*)?)", span):
            sub, rest = m.group(1), m.group(2)
            if sub not in subs:
                if sub not in ("SUB-COMMAND",):   # the placeholder of the usage line
                    bad.append(f"curvedrail {sub}")
                continue
            try:
                words = shlex.split(rest.replace("[", " ").replace("]", " ").replace("|", " "))
            except ValueError:
                words = rest.split()
            for w in words:
                flag = w.split("=")[0]
                if flag.startswith("--") and flag not in subs[sub]:
                    bad.append(f"curvedrail {sub} {flag}")
    assert not bad, f"{doc.name} names commands or flags the CLI does not have: {sorted(set(bad))}"


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_named_files_and_tests_exist(doc):
    bad = []
    for span in _code_spans(doc.read_text()):
        for tok in re.findall(r"[\w./-]+(?:::[\w\[\]-]+)?", span):
            tok = tok.rstrip(".")
            if not tok.startswith(TOP) or any(tok.startswith(o) for o in OUTPUTS):
                continue
            path, _, test = tok.partition("::")
            if any(c in path for c in "*<>{}") or not (ROOT / path).exists():
                if "*" not in path:
                    bad.append(tok)
                continue
            if test:
                name = test.split("[")[0]
                if not re.search(rf"^\s*(?:async )?def {re.escape(name)}\(", (ROOT / path).read_text(), flags=re.M):
                    bad.append(tok)
    assert not bad, f"{doc.name} names files or tests that do not exist: {sorted(set(bad))}"


_MISSING = object()


def _dotted_object(name: str):
    """The module ``a.b.c`` names, or the attribute (at any depth) of its longest module prefix;
    _MISSING if neither exists."""
    import importlib

    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:k]))
        except ImportError:
            continue
        try:
            for attr in parts[k:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return _MISSING
        return obj
    return _MISSING


@pytest.mark.parametrize("doc", [d for d in DOCS if d.name != "CHANGELOG.md"], ids=lambda p: p.name)
def test_named_python_objects_exist(doc):
    """Every ``curvedrail.x.y`` / ``railcosim.x.y`` the docs name in code is a module or an object
    in one (the code moved once; the changelog keeps the old names, as history does)."""
    names = set()
    for span in _code_spans(doc.read_text()):
        names |= set(re.findall(r"(?<![\w/.-])((?:curvedrail|railcosim)(?:\.[A-Za-z_]\w*)+)", span))
    bad = sorted(n for n in names if _dotted_object(n.rstrip(".")) is _MISSING)
    assert not bad, f"{doc.name}: names no module or object: {bad}"


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_links_and_anchors_resolve(doc):
    bad = []
    text = re.sub(r"```.*?```", "", doc.read_text(), flags=re.S)
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+://", target) or not re.match(r"^(?:#|[\w.-]*[./])", target):
            continue                            # a web link, or maths such as h[m](ξ)
        path, _, anchor = target.partition("#")
        dest = (doc.parent / path).resolve() if path else doc
        if not dest.exists():
            bad.append(target)
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            bad.append(target)
    assert not bad, f"{doc.name} links to missing files or headings: {bad}"


def test_readme_is_for_a_newcomer():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 260, f"README.md has {len(lines)} lines (about 250 is the rule)"
    ci = (ROOT / ".ci" / "run").read_text()
    first, second = lines[3], lines[4]             # the two commands, under the title
    assert "curvedrail demo" in first and "pytest" in second
    assert second.split("&&")[-1].strip() in ci and '".[test]"' in ci


# ------------------------------------------------------------------------------------------------
# The FMU variable tables in the docs against the model descriptions of real builds
# ------------------------------------------------------------------------------------------------
_CAUSALITY = {"input": "input", "output": "output", "parameter": "parameter",
              "calculated parameter": "calculatedParameter"}


def _base(name: str) -> str:
    return re.sub(r"\[[^\]]*\]", "[]", name)


def _doc_table(doc: Path, heading: str) -> dict:
    """{base name or 'prefix.*': causality} from the first two cells of the variable table under
    ``heading`` (the next heading of the same or a higher level ends it)."""
    text = doc.read_text()
    start = text.index(heading)
    level = heading.split(" ")[0]
    end = min((text.find(f"\n{h} ", start + 1) for h in ("#", "##", "###")[:len(level)]
               if text.find(f"\n{h} ", start + 1) > 0), default=len(text))
    names = {}
    for row in re.findall(r"^\| (`.+?) \| ([a-z ]+?)(?: \(|\s*\|)", text[start:end], flags=re.M):
        causality = _CAUSALITY[row[1].strip()]
        for name in re.findall(r"`([^`]+)`", row[0]):
            names[_base(name)] = causality
    return names


def _check_table(doc: Path, heading: str, fmu: Path, only_in_some_builds=()):
    from fmpy import read_model_description

    documented = _doc_table(doc, heading)
    prefixes = tuple(n[:-1] for n in documented if n.endswith(".*"))
    actual = {}
    for v in read_model_description(str(fmu)).modelVariables:
        actual.setdefault(_base(v.name), v.causality)
    missing = sorted(n for n in documented if not n.endswith(".*") and n not in actual
                     and n not in only_in_some_builds)
    undocumented = sorted(n for n in actual if n not in documented and not n.startswith(prefixes))
    wrong = sorted(f"{n}: {documented[n]} in the docs, {c} in the FMU" for n, c in actual.items()
                   if n in documented and documented[n] != c)
    assert not (missing or undocumented or wrong), (
        f"{doc.name} '{heading}' against {fmu.name}: documented but not in the FMU {missing}; "
        f"in the FMU but not documented {undocumented}; causality differs {wrong}")


@pytest.fixture(scope="module")
def force_fmus(tmp_path_factory):
    pytest.importorskip("pythonfmu")
    from fmu_builds import small_fmus

    return small_fmus(tmp_path_factory)


@pytest.fixture(scope="module")
def contact_fmus(tmp_path_factory):
    pytest.importorskip("pythonfmu")
    from fmu_builds import greens_cache, small_case
    from railcosim.fmus import build

    out = tmp_path_factory.mktemp("docs_contact_fmus")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CURVEDRAIL_CACHE", str(greens_cache(tmp_path_factory)))
        return build.build_contact_fmus(small_case(), out)


#: The rail FMU's variables of the build in both planes ([fmu] lateral = true) only
LATERAL_VARIABLES = ("Fy[]", "uy[]", "uy_free[]", "C_yy[]", "C_zy[]", "C_yz[]", "C_zy_sub[]", "C_yz_sub[]", "obs.uy", "obs.vy", "obs.ay", "obs.uy_sub[]", "obs.vy_sub[]", "obs.ay_sub[]",
                     "rail.lateral_shear_coef", "rail.head_height", "rail.foot_height",
                     "support.lateral_k", "support.lateral_c", "support.longitudinal_k", "support.longitudinal_c",
                     "ballast.lateral_k", "ballast.lateral_c")


def test_rail_fmu_table_lists_every_variable(force_fmus):
    # phi[i] exists only in builds with eccentric contact (wheel.e[i] != 0) or in both planes, as
    # its row says; the lateral rows only in the build in both planes (the next test)
    _check_table(ROOT / "docs" / "fmus.md", "## The rail FMU", force_fmus / "CurvedRailTrack.fmu",
                 only_in_some_builds=("phi[]",) + LATERAL_VARIABLES)


def test_rail_fmu_table_lists_every_variable_of_the_build_in_both_planes(tmp_path_factory):
    pytest.importorskip("pythonfmu")
    from fmu_builds import small_fmus

    _check_table(ROOT / "docs" / "fmus.md", "## The rail FMU",
                 small_fmus(tmp_path_factory, lateral=True) / "CurvedRailTrack.fmu")


#: The vehicle FMU's variables of the build in both planes only
VEHICLE_LATERAL_VARIABLES = ("Fy[]", "track.curvature", "track.cant", "track.rail_distance")


def test_vehicle_fmu_table_lists_every_variable(force_fmus):
    _check_table(ROOT / "docs" / "fmus.md", "## The vehicle FMU", force_fmus / "MetroTrain.fmu",
                 only_in_some_builds=VEHICLE_LATERAL_VARIABLES)


def test_vehicle_fmu_table_lists_every_variable_of_the_build_in_both_planes(tmp_path_factory):
    pytest.importorskip("pythonfmu")
    from fmu_builds import small_fmus

    _check_table(ROOT / "docs" / "fmus.md", "## The vehicle FMU",
                 small_fmus(tmp_path_factory, lateral=True) / "MetroTrain.fmu")


def test_contact_form_table_lists_every_variable(contact_fmus):
    _check_table(ROOT / "docs" / "cosimulation.md", "## The contact form's contract", contact_fmus["rail"],
                 only_in_some_builds=("Fy[]", "uy[]", "phi[]", "obs.uy", "obs.vy", "obs.ay") + LATERAL_VARIABLES[-9:])


@pytest.mark.parametrize("lateral", [False, True])
def test_two_rail_vehicle_fmu_table_lists_every_variable(tmp_path_factory, lateral):
    pytest.importorskip("pythonfmu")
    from fmu_builds import small_case
    from railcosim.fmus import build
    from railcosim.jobs import two_rails

    case = small_case()
    case["track"]["rails"] = 2
    case["coupling"] = {"form": "contact"}
    pv, n_cars = two_rails.vehicle_parameters(case)
    fmu = build.build_fmu("MetroTrainTwoRails", {"n_cars": n_cars, "parameters": pv, "lateral": lateral},
                          tmp_path_factory.mktemp("docs_two_rails"), two_rails.vehicle_units(n_cars, lateral))
    _check_table(ROOT / "docs" / "two-rails.md", "## The FMUs", fmu,
                 only_in_some_builds=() if lateral else ("Fy_left[]", "Fy_right[]"))


def test_the_public_api_documents_its_parameters():
    """Each entry point that docs/code.md lists as the public API says its parameters (and, for
    a function, what it returns) in numpydoc sections, and names every argument there."""
    import inspect

    text = (ROOT / "docs" / "code.md").read_text()
    section = text.split("## The public API", 1)[1].split("\n## ", 1)[0]
    names = re.findall(r"`((?:curvedrail|railcosim)\.[\w.]+)`", section)
    assert len(names) >= 10, names
    bad = []
    for name in names:
        obj = _dotted_object(name)
        assert obj is not _MISSING, name
        doc = inspect.getdoc(obj) or ""
        fn = obj.__init__ if inspect.isclass(obj) else obj
        args = [a for a in inspect.signature(fn).parameters if a not in ("self", "cls")]
        params = doc.split("Parameters\n----------\n", 1)[-1].split("\n\n", 1)[0] if "Parameters" in doc else ""
        listed = {n.strip() for line in params.splitlines() if line and not line[0].isspace()
                  for n in line.split(":")[0].split(",")}
        missing = [a for a in args if a not in listed]
        if "Parameters\n----------" not in doc or missing:
            bad.append(f"{name}: Parameters section {'missing' if 'Parameters' not in doc else 'lacks ' + str(missing)}")
        if not inspect.isclass(obj) and "Returns\n-------" not in doc:
            bad.append(f"{name}: no Returns section")
    assert not bad, bad
