"""The dataset: route files (the contract between collecting and training), the manifest,
and the ``parking-data`` tools (inspect, verify, plot, render, CARLA import / export).

The trainer reads routes only through this package (:mod:`collector.dataset.routefile`).
"""
