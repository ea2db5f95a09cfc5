"""The recorded-runs wing: a bag read back as episodes (:mod:`.bag_episodes`), its integrity
and audit (:mod:`.bag_integrity`, :mod:`.audit`, :mod:`.audit_result`), its advisors' skill
and human side (:mod:`.advisor_session`, :mod:`.advisor_plots`, :mod:`.advisor_html`), and
``ccrl analyze``'s report (:mod:`.bag_report`, :mod:`.bag_analysis`, :mod:`.bag_plots`,
:mod:`.report_html`, the page's parts in :mod:`.page`; :mod:`.browser` opens it). Imports the
sweep and advisor wings, never the study wing."""
