"""Roll-outs, episode metrics tables and top-down figures."""
