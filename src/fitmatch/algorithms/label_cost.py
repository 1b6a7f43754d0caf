"""Scene-dependent label costs β for EFM: :mod:`fitmatch.algorithms.efm.label_cost` (re-exported)."""

from fitmatch.algorithms.efm.label_cost import (RULES, chance_savings, label_cost_rule, model_saving, parse_rule,
                                                strongest_savings, support_label_cost)

__all__ = ["RULES", "chance_savings", "label_cost_rule", "model_saving", "parse_rule", "strongest_savings",
           "support_label_cost"]
