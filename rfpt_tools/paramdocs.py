"""Generated parameter files: ``config/*.yaml`` and ``docs/PARAMETERS.md`` from the ParamSpec tables.

``python -m rfpt_tools.paramdocs --write-config`` regenerates them; a test checks they are current.
A tool (top layer): it reads the tables of every domain package.
"""
from __future__ import annotations

import argparse
import os

from rfpt_bridge.bridge_params import BRIDGE_PARAMS
from rfpt_common.paramspec import ParamTable, markdown_table, ros_params_lines, to_ros_params_yaml
from rfpt_controller.params import CONTROLLER_NODE_PARAMS, CONTROLLER_PARAMS
from rfpt_record.recorder_params import RECORDER_PARAMS
from rfpt_sim.params import PLANT_PARAMS, SIM_NODE_PARAMS


def main(args=None) -> int:
    """Write ``config/{controller,sim,bridge,recorder,paper}.yaml`` and ``docs/PARAMETERS.md``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--write-config', action='store_true', help='regenerate the files')
    ap.add_argument('--root', default=os.path.join(os.path.dirname(__file__), '..'))
    ns = ap.parse_args(args)
    files = generated_files()
    if not ns.write_config:
        for path, text in files.items():
            print(f'--- {path}\n{text}')
        return 0
    for rel, text in files.items():
        path = os.path.join(ns.root, rel)
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with open(path, 'w', encoding='utf-8') as fh:
            fh.write(text)
        print(f'wrote {rel}')
    return 0


def _node_section(table: ParamTable) -> str:
    """The node-level parameters appended to a node's ros__parameters block."""
    return f"    # --- {table.title}\n" + ros_params_lines(table)


def _paper_yaml(table: ParamTable) -> str:
    """``config/paper.yaml``: the paper's published controller configuration, every value explicit.

    Runs the method as published whatever the project's defaults become:
    ``rfpt-experiment --params-file config/paper.yaml``.
    """
    head = ("# The paper's controller exactly as published (section 4): estimator eqs 30-33, the\n"
            "# multi-step rule of docs/DESIGN.md section 2, Λ = 15, K_c = 1e6, B_c = -1, A_c = 0.5/K_c,\n"
            "# n = 2, n_a = n_b = 3, P(0) = 100 I, s = 3. Values that differ from the project's defaults\n"
            "# are marked 'paper'. Use: rfpt-experiment --params-file config/paper.yaml\n")
    text = to_ros_params_yaml('controller', table, table.paper_values())
    differ = {s.name for s in table.specs if s.paper is not None}
    lines = []
    for line in text.splitlines():
        name = line.strip().split(':', 1)[0]
        lines.append(line + ('  # paper (project default differs)' if name in differ and not line.strip().startswith('#') else ''))
    return head + '\n'.join(lines) + '\n'


def generated_files() -> dict:
    """Relative path → content of every file generated from the parameter specs."""
    doc = ['# Parameters', '',
           'Generated from the parameter specs (`python -m rfpt_tools.paramdocs --write-config`). '
           'Each parameter is declared once; the ROS descriptors, `config/*.yaml`, the `--set` '
           'option of the tools and this page all come from that declaration.', '',
           '## Controller node (`controller`)', '', markdown_table(CONTROLLER_PARAMS),
           'Node wiring:', '', markdown_table(CONTROLLER_NODE_PARAMS),
           '## Simulator node (`sim`) / plant', '', markdown_table(PLANT_PARAMS),
           'Node wiring:', '', markdown_table(SIM_NODE_PARAMS),
           '## Serial bridge node (`bridge`)', '', markdown_table(BRIDGE_PARAMS),
           '## Recorder node (`recorder`)', '', markdown_table(RECORDER_PARAMS)]
    return {
        'config/controller.yaml': (to_ros_params_yaml('controller', CONTROLLER_PARAMS)
                                   + _node_section(CONTROLLER_NODE_PARAMS)),
        'config/sim.yaml': to_ros_params_yaml('sim', PLANT_PARAMS) + _node_section(SIM_NODE_PARAMS),
        'config/bridge.yaml': to_ros_params_yaml('bridge', BRIDGE_PARAMS),
        'config/recorder.yaml': to_ros_params_yaml('recorder', RECORDER_PARAMS),
        'config/paper.yaml': _paper_yaml(CONTROLLER_PARAMS),
        'docs/PARAMETERS.md': '\n'.join(doc),
    }


if __name__ == '__main__':
    raise SystemExit(main())
