"""hrsg_diagnosis: valve and outlet-sensor diagnosis beyond the paper (issue #13)."""
