# Table of contents (Jupyter Book 1.x). Only these files are built.
# Chapters follow the thesis; a chapter is listed once its notebook is in the repository.
format: jb-book
root: book/intro
chapters:
  - file: book/usage
  - file: notebooks/01_kinematics
  - file: notebooks/02_stiffness
  - file: notebooks/03_error_models
  - file: notebooks/04_level1
  - file: notebooks/05_level2
  - file: notebooks/06_case_study
  - file: notebooks/07_interval_validation
  - file: notebooks/08_tolerances
  - file: notebooks/09_design_atlas
  - file: book/references
