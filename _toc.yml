# Table of contents (Jupyter Book 1.x). Only these files are built.
# The chapters are numbered (figures, tables and exercises are numbered by them,
# Fig. 2.3 is the third figure of chapter 2); equations keep the thesis's numbers.
format: jb-book
root: book/intro
parts:
  - caption: Using deltalib
    chapters:
      - file: book/usage
  - caption: Chapters
    numbered: true
    chapters:
      - file: notebooks/01_kinematics
      - file: notebooks/02_stiffness
      - file: notebooks/03_error_models
      - file: notebooks/04_level1
      - file: notebooks/05_level2
      - file: notebooks/06_case_study
      - file: notebooks/07_interval_validation
      - file: notebooks/08_tolerances
      - file: notebooks/09_design_atlas
      - file: notebooks/10_calibration
      - file: notebooks/11_real_machines
      - file: notebooks/12_dynamics
  - caption: Reference
    chapters:
      - file: book/notation
      - file: book/glossary
      - file: book/references
