"""The study wing: a ``ccrl study`` folder read back (:mod:`.study_data`), analysed across
participants and conditions (:mod:`.study_report`, its record in :mod:`.study_result`), with
its plots and page (:mod:`.study_plots`, :mod:`.study_html`). The top wing of ``analysis``: it
reads every session's bag with the recorded-runs wing."""
