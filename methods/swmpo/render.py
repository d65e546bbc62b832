"""Rendering an FSM's JSON (``FSM.to_json``): Graphviz DOT and the text ``bench show`` prints."""

from __future__ import annotations

from typing import Any

from methods.swmpo.trees import rule_text


def _dot_escape(text: str) -> str:
    return text.replace("\\", "\\\\").replace('"', '\\"')


def to_dot(fsm_json: dict[str, Any]) -> str:
    """Graphviz DOT of an FSM's JSON: one node per state, one edge per transition with its rule."""
    lines = ["digraph fsm {", "  rankdir=LR;", "  node [shape=circle];",
             '  init [shape=box, style=dashed, label="start: best primitive on the first transition"];']
    names = fsm_json.get("state_names", {})
    for s in fsm_json["states"]:
        lines.append(f'  s{s} [label="{_dot_escape(names.get(str(s), f"mode {s}"))}"];')
    lines += [f"  init -> s{s} [style=dashed];" for s in fsm_json["states"]]
    for tr in fsm_json["transitions"]:
        label = "\\nor ".join(_dot_escape(rule_text([conj])) for conj in tr["rules"])
        lines.append(f'  s{tr["source"]} -> s{tr["target"]} [label="{label}"];')
    lines.append("}")
    return "\n".join(lines)


def format_fsm(fsm_json: dict[str, Any]) -> str:
    """Readable text of an FSM's JSON (what ``bench show`` prints for a SWMPO run)."""
    names = fsm_json.get("state_names", {})
    head = (f"FSM: {fsm_json['n_states']} states, {fsm_json['n_transitions']} transitions, "
            f"{fsm_json['n_tree_nodes']} tree nodes; predicates read {fsm_json['features']} features")
    lines = [head, "initial: " + fsm_json.get("initial", "")]
    lines.append("states: " + ", ".join(f"{s} ({names.get(str(s), '')})" for s in fsm_json["states"]))
    for tr in fsm_json["transitions"]:
        lines.append(f"  {tr['source']} -> {tr['target']} when")
        lines += [f"      {rule_text([conj])}" for conj in tr["rules"]]
    if not fsm_json["transitions"]:
        lines.append("  (no transitions: the FSM stays in its initial state)")
    return "\n".join(lines)
