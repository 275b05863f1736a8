"""Networks of DPCN: the intention network (appendix A) and PNSE (appendices B-C)."""
