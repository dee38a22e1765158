"""Reports: tables, Markdown, CSV, JSON and every plot (the only layer that imports matplotlib)."""
