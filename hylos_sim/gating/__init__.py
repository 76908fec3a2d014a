"""Gating in one room: scenarios over seeds (:mod:`.check`), the gates over seeds (:mod:`.gates`),
paired comparisons against a baseline (:mod:`.baseline`), the reports (:mod:`.reports`: table,
JUnit, markdown, JSON) and the controller checker (:mod:`.controller_check`)."""
