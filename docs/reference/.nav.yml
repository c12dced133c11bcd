nav:
  - cli.md
  - sweep-file.md
  - outputs.md
  - Python API: api
append_unmatched: true   # pages added later in this folder come last, alphabetically
