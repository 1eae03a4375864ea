"""What a run leaves: result files (:mod:`.results`), its outcome (columns, summary, wall-time split:
:mod:`.outcome`), spectra (:mod:`.spectra`), plots (:mod:`.plots`) and the exact reference with
constant wheel loads (:mod:`.exact`)."""
