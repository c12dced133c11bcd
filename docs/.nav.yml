# The site's navigation (mkdocs-awesome-nav). Pages listed here come in this order; a page
# added later under docs/ (or under a section's folder) that is not listed appears by itself
# through the glob entry below (and `append_unmatched` in the folders' .nav.yml), in
# alphabetical order, so mkdocs.yml never needs editing.
nav:
  - index.md
  - getting-started.md
  - How-to guides: how-to
  - overrides.md
  - ui.md
  - Concepts: concepts
  - avalanche_definitions.md
  - verdicts.md
  - Reference: reference
  - glossary.md
  - credentials.md
  - Results: results.md
  - benchmarks.md
  - testing.md
  - glob: "*"               # every page or folder added later, alphabetically
    ignore_no_matches: true
  - about.md
