# Re-analyse the paper's printed tables (no simulation): writes paper_tables.json, paper_tables.md and
# plots into Hydra's run dir.
name: paper_tables
