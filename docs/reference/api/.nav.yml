nav:
  - model.md
  - recording.md
  - catalogue.md
  - analysis.md
  - store.md
  - io.md
append_unmatched: true   # pages added later in this folder come last, alphabetically
