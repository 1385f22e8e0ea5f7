"""Datasets: schema and bad-input checks (:mod:`.schema`), the simulated CURA6 twin (:mod:`.twin`), the UR10e loader
(:mod:`.ur10e`), the generic CSV/Parquet + URDF + gains loader (:mod:`.generic`), the clip store (:mod:`.store`),
the paper's preprocessing (:mod:`.preprocess`), sets and splits (:mod:`.splits`), windows (:mod:`.windows`) and
dataset summaries (:mod:`.summary`). Submodules are imported on use (nothing is imported here).
"""
