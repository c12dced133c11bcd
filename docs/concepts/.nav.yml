nav:
  - model.md
  - catalogue.md
  - scaling-analysis.md
  - aggregation-jobs.md
  - sweep-service.md
  - reliability.md
append_unmatched: true   # pages added later in this folder come last, alphabetically
