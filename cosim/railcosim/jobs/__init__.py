"""What the command line runs: a co-simulation of a case (:mod:`.simulate`, with the contact form
:mod:`.contact_form` and both rails :mod:`.two_rails`), building the FMUs (:mod:`.build_fmus`), parameter
sweeps (:mod:`.sweep`), moving loads without a vehicle (:mod:`.moving_job`,
:mod:`.moving_finite_job`) and receptances (:mod:`.receptance`)."""
