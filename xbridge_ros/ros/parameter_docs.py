"""The parameter tables of the docs, generated from the nodes' ParameterSpec tables
(``scripts/parameter_docs.py`` writes them; tests/test_parameter_docs.py checks them).

Apart from :mod:`.parameters` so that the node modules' tables, which import it, are not
imported back by it (no import circle).
"""

from __future__ import annotations

from .muscle_parameters import MUSCLE_PARAMETERS, PER_MUSCLE
from .parameters import markdown_table
from .protocol_player import PARAMETERS as PLAYER_PARAMETERS


def documented_tables() -> dict[str, tuple[str, str]]:
    """Every generated parameter table of the docs: name -> (doc path relative to the
    repository root, the Markdown table the code's ParameterSpec table gives)."""
    sim = ("`use_sim_time`", "bool, false", "", "read-only in effect (a change is refused)")
    return {
        "muscle_node": ("docs/muscle_node.md", markdown_table(
            MUSCLE_PARAMETERS.values(), per_muscle=PER_MUSCLE,
            extra_rows=[sim + ("", "rclpy's own: run on `/clock`")])),
        "protocol_player": ("docs/protocol_player.md", markdown_table(
            PLAYER_PARAMETERS.values(),
            extra_rows=[("`use_sim_time`", "bool, false", "", "read-only",
                         "rclpy's own: time the playback on `/clock`")])),
    }
