"""Every document a tracked file refers to is in the repository (the package stands alone).

Scans the tracked text files for document paths (``*.md``, ``*.pdf``) and resolves each against the
repository root, the referring file's folder and ``docs/``; a path that resolves nowhere, or any
reference out of the repository (``../shared/``, an absolute ``/work/`` path), fails with the file and
line that holds it.
"""
import pathlib
import re
import subprocess
import pytest

pytestmark = pytest.mark.unit


ROOT = pathlib.Path(__file__).resolve().parents[1]
DOC_PATH = re.compile(r'(?<![\w/.:-])((?:\.\.?/)*[\w./-]*[\w-]\.(?:md|pdf))\b')
#: Documents referenced before they are written, each with who adds it. Keep this empty: an entry is a
#: dangling reference the suite tolerates for now (remove it when the document lands).
PENDING: dict = {}
OUTSIDE = re.compile(r'\.\./shared/|/work/(?:shared|main|wt-)')


def tracked_text_files():
    names = subprocess.run(['git', 'ls-files'], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    for name in names:
        path = ROOT / name
        if not path.is_file():
            continue
        try:
            yield name, path.read_text(encoding='utf-8')
        except UnicodeDecodeError:
            continue  # binary


def test_every_referenced_document_exists():
    missing = []
    for name, text in tracked_text_files():
        if name == 'test/test_doc_references.py':
            continue  # its own docstring names the patterns
        here = (ROOT / name).parent
        for lineno, line in enumerate(text.splitlines(), 1):
            if OUTSIDE.search(line):
                missing.append(f'{name}:{lineno}: refers outside the repository: {line.strip()}')
            for ref in DOC_PATH.findall(line):
                if ref.startswith(('http', 'www.')) or ref in PENDING:
                    continue
                candidates = (ROOT / ref, here / ref, ROOT / 'docs' / ref)
                if not any(c.resolve().is_file() and ROOT in c.resolve().parents for c in candidates):
                    missing.append(f'{name}:{lineno}: {ref}')
    assert not missing, 'references to documents not in the repository:\n' + '\n'.join(missing)


def test_design_document_has_the_sections_the_code_cites():
    design = (ROOT / 'docs' / 'DESIGN.md').read_text(encoding='utf-8')
    sections = set(re.findall(r'^## (\d+)\.', design, re.M))
    cited = set()
    for name, text in tracked_text_files():
        cited.update(re.findall(r'DESIGN(?:\.md)? §(\d+)', text))
    assert cited and cited <= sections, f'cited sections {sorted(cited - sections)} are not in docs/DESIGN.md'
