"""Analysis tools: admittance parameter selection (Appendix A), reports and campaigns."""
