"""What the experiment scripts share: timing, tables, claims, plotting, the paper's values."""
