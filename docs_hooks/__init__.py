"""mkdocs hooks and generators of the documentation site (mkdocs.yml)."""
