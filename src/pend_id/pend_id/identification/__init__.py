"""Black-box identification (SPEC section 3): polynomial models (:mod:`.polynomial`), ARX by least
squares (:mod:`.arx`), ARMAX by prediction error (:mod:`.armax`, compiled kernels in
:mod:`.armax_kernels`), k-step prediction and simulation (:mod:`.predict`), fit and residual tests
(:mod:`.metrics`), excitation signals (:mod:`.excitation`), the thesis' protocol on its real runs
(:mod:`.thesis`) and the project's one least-squares engine (:mod:`.lsq`, also used by the grey-box
fits of :mod:`pend_id.diagnosis`)."""
