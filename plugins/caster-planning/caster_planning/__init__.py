"""Planning with learned skills: skeleton proposers."""
