# Hand-typed numbers the drift test (tests/test_docs_drift.py) lets stand, per page, with why:
# citation (a year, a page of a paper), constant (CartPole's 475 and 500, a bound, a version),
# setting (a hyperparameter or a budget a run was given), history (figures as a past release
# measured them: the changelog, the upgrade notes). A measured figure is never listed: it is
# a marker on a committed file (contributing.md says how). A number on a page that is neither a marker nor listed here fails the test; so does an entry
# whose number is no longer on its page.
benchmark-notes.md:
  constant: ["500", "0.21", "4.8", "2.39", "0.419", "475"]
  setting: ["50,000", "256", "1,000", "30,000", "0.01", "200", "0.02", "0.005", "0.98", "128", "20 us", "9.5", "1.8", "9.7", "1.2"]
  history: ["75 us"]
changelog.md:
  history: ["0.3", "0.2", "130", "143", "500,000,000", "10,000", "100", "0.99", "1000", "400", "225", "150", "164", "173", "360", "20 %", "0.4", "1.2", "1.5", "128", "2026", "27,000", "5 minutes"]
citing.md:
  constant: ["2.0"]
concepts.md:
  constant: ["2.39", "0.21"]
contributing.md:
  setting: ["0.2", "8 minutes", "800"]
  constant: ["400"]
distributed.md:
  citation: ["2018"]
  constant: ["500", "475", "107", "130", "143"]
  setting: ["0.4", "20,000"]
experimenting.md:
  citation: ["2021", "154"]
  constant: ["475"]
  setting: ["20,000", "0.25", "0.98", "0.99", "0.995", "100", "256", "0.01", "0.1", "100,000", "30,000", "40,000", "10,000", "50,000", "101", "75 %", "95 %", "50 %", "2,000", "2 %"]
experiments.md:
  citation: ["2026"]
  constant: ["500", "475", "500s"]
  setting: ["0.99", "200", "0.02", "50,000", "30,000", "0.2", "0.1", "0.6", "0.4", "20,000", "5,000", "95 %", "75 %"]
family/distributional.md:
  citation: ["2017"]
  setting: ["0.99"]
family/index.md:
  citation: ["2021", "69.1", "76.6"]
  setting: ["50,000", "256", "10,000", "20,000", "100,000", "1,000", "100", "5,000", "1 %"]
family/munchausen.md:
  citation: ["2020"]
  setting: ["0.9", "0.03", "100,000"]
family/noisy.md:
  citation: ["2018"]
  setting: ["0.5"]
family/pqn.md:
  citation: ["2024"]
  setting: ["100,000", "5 minutes"]
family/rainbow.md:
  citation: ["2018"]
  setting: ["0.5", "0.4", "6.25", "20,000", "100,000", "1.5", "8,000"]
family/recurrent.md:
  citation: ["2015", "2019"]
  constant: ["1.5x"]
  setting: ["128", "0.9", "0.6", "0.997", "1,500", "700", "100", "6,000", "256"]
getting-started.md:
  constant: ["3.10", "475", "1.2"]
  setting: ["1,000"]
guides/metrics.md:
  constant: ["500"]
  setting: ["20,000"]
guides/pixels.md:
  citation: ["2019"]
  setting: ["1,000", "150,000", "500,000", "2.5"]
  constant: ["180"]
  history: ["80 ms"]
guides/troubleshooting.md:
  constant: ["2.39", "0.21"]
  setting: ["0.2"]
offline.md:
  citation: ["2020", "2019"]
  constant: ["475"]
  setting: ["200"]
picking.md:
  citation: ["150", "225", "164", "173", "360", "120"]
  constant: ["255", "1000", "48 of 50", "49 of 50"]
  setting: ["0.4", "60,000", "30,000", "50,000", "100,000", "7.5", "20 %", "1.2", "1.5", "40 ms", "0.15", "25,000"]
recipes.md:
  setting: ["75 %"]
references.md:
  citation: ["2015", "518", "2016", "1988", "2018", "2017", "2020", "2024", "2019", "2013", "2012", "2021", "2011"]
migration.md:
  constant: ["27,000", "108,000"]
results.md:
  constant: ["475", "110"]
  setting: ["20,000", "1,000", "100,000", "100", "30,000", "200", "10,000", "150,000", "120,000"]
  citation: ["76.6", "69.1", "154", "103", "2019"]
  history: ["80 ms"]
spaces.md:
  citation: ["2018"]
  constant: ["255", "0.4"]
