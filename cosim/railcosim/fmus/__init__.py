"""The project's FMUs of a case: building them with pythonfmu, their parameters from the case, the
contact form's contract (:mod:`.build`), and the co-simulation as an SSP archive (:mod:`.ssp`)."""
