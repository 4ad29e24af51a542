"""The package's import layers (docs/DESIGN.md, "Layers"), checked by walking every module's imports.

- ``rfpt_common`` (bottom): imports nothing of the project but itself.
- ``rfpt_controller``, ``rfpt_sim``, ``rfpt_bridge``, ``rfpt_record`` (domains): ``rfpt_common``,
  themselves, and only the sideways edges in :data:`SIDEWAYS`.
- ``rfpt_tools`` (top): anything.

No module imports a private name (``_x``) of another module, neither ``from m import _x`` nor
``m._x`` on an imported project module. Imports inside functions count like top-level ones.
"""
import ast
import pathlib
import sys

import pytest

from rfpt_common.packaging import PYTHON_PACKAGES

pytestmark = pytest.mark.unit


ROOT = pathlib.Path(__file__).resolve().parents[1]
COMMON, TOOLS = 'rfpt_common', 'rfpt_tools'
DOMAINS = ('rfpt_controller', 'rfpt_sim', 'rfpt_bridge', 'rfpt_record')
#: Allowed sideways edges between domain packages, each with its reason.
SIDEWAYS = {
    ('rfpt_sim', 'rfpt_controller'): 'the offline experiment runner closes the controller loop around the plant',
    ('rfpt_bridge', 'rfpt_sim'): 'the board emulator drives the plant',
    ('rfpt_record', 'rfpt_controller'): 'report uses the Table 1 indices, identify the Hammerstein model, '
                                        "both the controller's parameter defaults",
}


def allowed(src: str, dst: str) -> bool:
    """May package ``src`` import package ``dst``?"""
    if src == dst or dst == COMMON or src == TOOLS:
        return True
    if src == COMMON:
        return False
    return dst in DOMAINS and (src, dst) in SIDEWAYS


def project_imports(path: pathlib.Path):
    """(line, imported module, imported names or None) of every project import in ``path``."""
    tree = ast.parse(path.read_text(encoding='utf-8'), str(path))
    pkg = path.relative_to(ROOT).parts[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name, None, a.asname
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                module = '.'.join([pkg] + ([node.module] if node.module else []))
            else:
                module = node.module or ''
            yield node.lineno, module, [a.name for a in node.names], None


def modules():
    for pkg in PYTHON_PACKAGES:
        yield from sorted((ROOT / pkg).rglob('*.py'))


def layer_violations(paths) -> list:
    out = []
    for path in paths:
        src = path.relative_to(ROOT).parts[0]
        for line, module, _names, _as in project_imports(path):
            dst = module.split('.')[0]
            if dst in PYTHON_PACKAGES and not allowed(src, dst):
                out.append(f'{path.relative_to(ROOT)}:{line}: {src} imports {module}')
    return out


def private_violations(paths) -> list:
    out = []
    module_files = {str(p.relative_to(ROOT)) for p in modules()}
    for path in paths:
        rel = path.relative_to(ROOT)
        this = '.'.join(rel.with_suffix('').parts)
        aliases = {}
        for line, module, names, asname in project_imports(path):
            if module.split('.')[0] not in PYTHON_PACKAGES:
                continue
            if names is None:
                aliases[asname or module.split('.')[0]] = module
                continue
            for name in names:
                if name.startswith('_') and not name.startswith('__') and module != this:
                    out.append(f'{rel}:{line}: imports private {module}.{name}')
                elif f'{module}.{name}'.replace('.', '/') + '.py' in module_files:
                    aliases[name] = f'{module}.{name}'
        tree = ast.parse(path.read_text(encoding='utf-8'), str(path))
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                    and node.attr.startswith('_') and not node.attr.startswith('__')):
                out.append(f'{rel}:{node.lineno}: uses private {aliases[node.value.id]}.{node.attr}')
    return out


def test_every_package_is_in_a_layer():
    assert set(PYTHON_PACKAGES) == {COMMON, TOOLS, *DOMAINS}


def test_imports_follow_the_layers():
    bad = layer_violations(list(modules()))
    assert not bad, 'import against the layers:\n' + '\n'.join(bad)


def test_no_module_imports_another_modules_private_names():
    bad = private_violations(list(modules()))
    assert not bad, 'private names used across modules:\n' + '\n'.join(bad)


@pytest.mark.parametrize('src, code, expect', [
    ('rfpt_common/x.py', 'from rfpt_controller.params import CONTROLLER_PARAMS\n', 'rfpt_common imports'),
    ('rfpt_controller/x.py', 'import rfpt_sim.plant\n', 'rfpt_controller imports'),
    ('rfpt_record/x.py', 'def f():\n    from rfpt_tools.run import main\n', 'rfpt_record imports'),
    ('rfpt_sim/x.py', 'from rfpt_record.report import load_run\n', 'rfpt_sim imports'),
])
def test_the_check_catches_a_back_edge(tmp_path, monkeypatch, src, code, expect):
    """The walk itself: a back-edge (also one inside a function) is reported."""
    monkeypatch.setattr(sys.modules[__name__], 'ROOT', tmp_path)
    path = tmp_path / src
    path.parent.mkdir(parents=True)
    path.write_text(code)
    bad = layer_violations([path])
    assert bad and expect in bad[0]


def test_the_check_catches_a_private_import(tmp_path, monkeypatch):
    monkeypatch.setattr(sys.modules[__name__], 'ROOT', tmp_path)
    (tmp_path / 'rfpt_record').mkdir()
    (tmp_path / 'rfpt_record' / 'report.py').write_text('def _lookup():\n    pass\n')
    path = tmp_path / 'rfpt_record' / 'identify.py'
    path.write_text('from rfpt_record.report import _lookup\nfrom rfpt_record import report\nreport._lookup()\n')
    monkeypatch.setattr(sys.modules[__name__], 'modules', lambda: iter([tmp_path / 'rfpt_record' / 'report.py', path]))
    bad = private_violations([path])
    assert any('imports private rfpt_record.report._lookup' in b for b in bad), bad
    assert any('uses private rfpt_record.report._lookup' in b for b in bad), bad
